# The numerical and configuration libraries, bottom of the dependency graph first.
# Each subfolder is one library target gps::<folder>:
#   base      checks, seeded random streams
#   sim       quadcopter plants (simplified, rotor)
#   control   tilt-prioritised demonstrator, demonstrations, demonstration sub-policies
#   config    experiment configuration (proto), sweep files, job identity
#   traj      TVLG policies, Gaussian propagation, KL, LQR C-step
#   dynamics  GMM, NIW-prior dynamics fit
#   policy    neural-network global policy (S-step)
foreach(lib IN ITEMS base sim traj control config dynamics policy)
  add_subdirectory(${lib})
endforeach()
