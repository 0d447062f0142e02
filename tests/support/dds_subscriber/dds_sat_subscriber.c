/* An independent canyon/SatelliteStatus + canyon/NavSolution subscriber: plain C against the
 * Cyclone DDS C API and types that idlc generates from config/canyon_types.idl in the test build
 * (not canyon's own listener or its generated copy). Prints one line per satellite of every
 * SatelliteStatus sample and one per NavSolution, then exits after `count` NavSolutions or when
 * nothing arrived for `idle_s` seconds once something had:
 *   S <gpst_ns> <sys><prn> <los_class> <delay_valid> <nlos_delay_m> <used> <reason> <class_sensor>
 *     <kind> <residual_valid> <residual_m> <weight>
 *   N <gpst_ns> <fix_type> <quality> <mode> <sats_used> <sats_tracked> <rx_ns> <publish_ns>
 * Usage: dds_sat_subscriber DOMAIN COUNT IDLE_S */
#include <stdio.h>
#include <stdlib.h>

#include "canyon_types.h"
#include "dds/dds.h"

static void print_sats(const canyon_SatelliteStatus* s) {
  for (uint32_t i = 0; i < s->satellites._length; ++i) {
    const canyon_SatelliteEntry* e = &s->satellites._buffer[i];
    printf("S %lld %c%02u %d %d %.3f %d %u %u %u %d %.3f %g\n", (long long)s->gpst_ns, e->system,
           (unsigned)e->prn, (int)e->los_class, e->delay_valid ? 1 : 0, (double)e->nlos_delay_m,
           e->used ? 1 : 0, (unsigned)e->reason, (unsigned)e->class_sensor, (unsigned)e->kind,
           e->residual_valid ? 1 : 0, (double)e->residual_m, (double)e->weight);
  }
}

int main(int argc, char** argv) {
  if (argc != 4) {
    fprintf(stderr, "usage: %s DOMAIN COUNT IDLE_S\n", argv[0]);
    return 2;
  }
  const dds_domainid_t domain = (dds_domainid_t)atoi(argv[1]);
  const int count = atoi(argv[2]);
  const double idle_s = atof(argv[3]);
  const dds_entity_t pp = dds_create_participant(domain, NULL, NULL);
  if (pp < 0) {
    fprintf(stderr, "dds_create_participant: %s\n", dds_strretcode(-pp));
    return 1;
  }
  /* The QoS the IDL's header comment promises: NavSolution reliable, SatelliteStatus best effort
   * (a reader may ask for less, never more); both volatile. Keep all: count every sample. */
  dds_qos_t* nav_qos = dds_create_qos();
  dds_qset_reliability(nav_qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(10));
  dds_qset_history(nav_qos, DDS_HISTORY_KEEP_ALL, 0);
  dds_qos_t* sat_qos = dds_create_qos();
  dds_qset_reliability(sat_qos, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(sat_qos, DDS_HISTORY_KEEP_ALL, 0);
  const dds_entity_t nav_topic =
      dds_create_topic(pp, &canyon_NavSolution_desc, "canyon/NavSolution", NULL, NULL);
  const dds_entity_t sat_topic =
      dds_create_topic(pp, &canyon_SatelliteStatus_desc, "canyon/SatelliteStatus", NULL, NULL);
  const dds_entity_t nav_reader = dds_create_reader(pp, nav_topic, nav_qos, NULL);
  const dds_entity_t sat_reader = dds_create_reader(pp, sat_topic, sat_qos, NULL);
  dds_delete_qos(nav_qos);
  dds_delete_qos(sat_qos);
  if (nav_reader < 0 || sat_reader < 0) {
    fprintf(stderr, "dds_create_reader failed\n");
    return 1;
  }
  printf("READY\n");
  fflush(stdout);
  int navs = 0;
  dds_time_t last = 0;
  for (;;) {
    void* samples[1] = {NULL};
    dds_sample_info_t info[1];
    int got = 0;
    while (dds_take(sat_reader, samples, info, 1, 1) > 0) {
      if (info[0].valid_data) print_sats((const canyon_SatelliteStatus*)samples[0]);
      dds_return_loan(sat_reader, samples, 1);
      samples[0] = NULL;
      got = 1;
    }
    while (dds_take(nav_reader, samples, info, 1, 1) > 0) {
      if (info[0].valid_data) {
        const canyon_NavSolution* n = (const canyon_NavSolution*)samples[0];
        printf("N %lld %d %d %d %u %u %lld %lld\n", (long long)n->gpst_ns, (int)n->fix_type,
               (int)n->quality, (int)n->mode, (unsigned)n->sats_used, (unsigned)n->sats_tracked,
               (long long)n->rx_mono_ns, (long long)n->publish_mono_ns);
        ++navs;
      }
      dds_return_loan(nav_reader, samples, 1);
      samples[0] = NULL;
      got = 1;
    }
    fflush(stdout);
    const dds_time_t now = dds_time();
    if (got) last = now;
    if (count > 0 && navs >= count) break;
    if (last != 0 && (double)(now - last) * 1e-9 > idle_s) break;
    if (last == 0 && (double)now * 1e-9 > 0 && navs == 0) {
      /* nothing yet: keep waiting (the test bounds the run) */
    }
    dds_sleepfor(DDS_MSECS(5));
  }
  dds_delete(pp);
  return 0;
}
