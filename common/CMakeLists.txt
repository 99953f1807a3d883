# The numerical, configuration and transport libraries shared by workers and the coordinator,
# bottom of the dependency graph first. Nothing here includes a header of worker/, coordinator/ or
# app/ (scripts/check-includes.sh). Each subfolder is one library target gps::<folder>:
#   base      checks, seeded random streams, Status, exit codes, the BLAKE2b hash, process logger
#   sim       quadcopter plants (simplified, rotor)
#   control   tilt-prioritised demonstrator, demonstrations, demonstration sub-policies
#   config    experiment configuration (proto), sweep files, job identity
#   traj      TVLG policies, Gaussian propagation, KL, LQR C-step
#   dynamics  GMM, NIW-prior dynamics fit
#   policy    neural-network global policy (S-step)
#   farm      the farm's transport: wire framing, CURVE keys and handshake watch, polling
foreach(lib IN ITEMS base sim traj control config dynamics policy farm)
  add_subdirectory(${lib})
endforeach()
