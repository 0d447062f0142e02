# u-blox M8T-class receiver fitted to UrbanNav TST (issue 19, item 3) by
# tools/sim/calibrate_receiver.py on TOW 46701-46848 (seed 1; score segment 47041-47185).
# Objective: KS(C/N0 LOS) + KS(C/N0 NLOS) + |dn|/n + (1 - Jaccard):
#   fit 0.919 (defaults 1.707), score 1.100 (defaults 1.809).
# Keys of a scenario's receiver: section; absent keys keep the presets' defaults.
cn0_zenith_dbhz: 37
cn0_horizon_dbhz: 34
tracking_threshold_dbhz: 10
acquisition_threshold_dbhz: 20
reflection_loss_db: 7
cn0_noise_db: 1
