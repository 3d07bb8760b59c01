# Imperfections the simulator node imposes (swingup_sim.imperfections.Imperfections), SI units
# and radians; every value 0 = off (the paper's ideal sensing and actuation); Imperfections()
# reads its defaults from this file (installed to share/swingup_sim/config). For the
# simulator node only: pass it after sim.yaml (--params-file config/imperfections.yaml).
# The model-mismatch fields act on the controller's bar and are refused by the simulator:
# give the controller other bar.* values instead. The joint torque limit is the simulator's
# sim.torque_limit_scale (sim.yaml). Floats keep a decimal point: ROS refuses an integer
# literal for a double parameter.
/**:
  ros__parameters:
    imperfections:
      mass_error: 0.0           # 1, controller's m = true x (1 + this) (controller side: keep 0 here)
      inertia_error: 0.0        # 1, controller's I (controller side: keep 0 here)
      com_offset_error: 0.0     # 1, controller's l (controller side: keep 0 here)
      nu_error: 0.0             # 1, controller's nu (controller side: keep 0 here)
      theta_noise_std: 0.0      # rad, white Gaussian noise on the published theta
      theta_dot_noise_std: 0.0  # rad/s, white Gaussian noise on the published theta_dot
      latency_s: 0.0            # s, the published bar is this late (whole control periods)
      force_delay_s: 0.0        # s, pure delay of the gripper's normal force (whole periods)
      force_lag_s: 0.0          # s, first-order time constant of the gripper's force
      accel_limit: 0.0          # m/s^2, largest |pivot acceleration| realised (0 = none)
      seed: 0                   # 1, noise seed (the k-th reset draws from (seed, k))
