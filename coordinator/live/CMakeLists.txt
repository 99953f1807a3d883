# gps::live: what only a running coordinator knows and the store does not hold (connected workers,
# leases as renewed in memory) as plain types, and the thread-safe hand-over of its latest snapshot
# to readers on other threads (live_farm.h). The lowest library of the coordinator side, so that
# the coordinator (gps::server, which publishes) and the dashboard (which reads) share the types
# without either depending on the other; app/ connects the two. Not in common/farm: workers and
# clients never see a snapshot (what clients see goes over the wire, farm.StatusReply).
gps_add_library(live
  SOURCES src/live_farm.cc)
