# The farm's coordinator side, one library each: the coordinator's live state as plain types
# (live/), the results store (store/), the job state machine
# (scheduler/), the report (report/), the report's input read from a store (report_input/), the live
# web dashboard (dashboard/), the submit / status / cancel clients (client/), the coordinator process
# (server/) and the embedded `run` (embedded/).
# The transport they share with the workers is common/farm; nothing here includes a header of
# worker/ (scripts/check-includes.sh).
foreach(lib IN ITEMS live store scheduler report report_input dashboard client server embedded)
  add_subdirectory(${lib})
endforeach()
