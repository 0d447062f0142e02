# u-blox M8T-class receiver fitted to UrbanNav TST (issue 19, item 3) by
# tools/sim/calibrate_receiver.py on TOW 46701-46848 (seed 1; score segment 47041-47185).
# Objective: KS(C/N0 LOS) + KS(C/N0 NLOS) + |dn|/n + (1 - Jaccard) + KS(NLOS error)
#   + NLOS error median term + WLS term + 1-s C/N0 change term:
#   fit 1.035 (defaults 2.892), score 2.071 (defaults 3.451).
# Keys of a scenario's receiver: section; absent keys keep the presets' defaults.
cn0_zenith_dbhz: 40
cn0_horizon_dbhz: 22
tracking_threshold_dbhz: 14
acquisition_threshold_dbhz: 21
reflection_loss_db: 4
diffraction_loss_db: 10
cn0_fade_sigma_db: 3
cn0_fade_tau_s: 600
scatter_loss_db: 22
scatter_excess_mean_m: 80
scatter_excess_min_m: 15
blocker_rate_hz: 0
blocker_max_elevation_deg: 60
blocker_duration_s: 10
blocker_loss_db: 25
cn0_noise_db: 1
diffuse_scattering: true
