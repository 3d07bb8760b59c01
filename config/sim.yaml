# The simulator node (SI units, radians). sim.* is swingup_sim.simulator.SimConfig; the rest
# are the node's own settings (swingup_sim.simulator_node.NodeConfig); both read their
# defaults from this file (installed to share/swingup_sim/config). Floats keep a decimal
# point: ROS refuses an integer literal for a double parameter. Under /** rather than
# simulator: so that a command-line -p (a /** override in Jazzy) wins over this file; only
# the simulator loads it.
/**:
  ros__parameters:
    sim:
      physics_dt: 1.0e-4          # s, physics substep
      control_dt: 1.0e-3          # s, control period (one lockstep step); multiple of physics_dt
      karnopp_epsilon: 1.0e-3     # rad/s, half-width of Karnopp's stick band
      friction_enabled: true      # false: no drag on a slipping bar (eq. 15); holding still works
      physical_reaction: true     # linear slip checks m (a_COM - g); false: the paper's m a_COM
      gripper_length: 0.1         # m, tool0 to the jaw centre (pivot) along the gripper axis
      auto_pivot: true            # start the pivot farthest from the arm's singular reach
      pivot_x: 0.55               # m, initial pivot x if auto_pivot is false
      pivot_z: 0.0                # m, initial pivot z if auto_pivot is false
      kp_vertical: 2500.0         # 1/s^2, PD stiffness on the pivot height
      kd_vertical: 100.0          # 1/s, PD damping on the pivot vertical velocity
      kp_pitch: 2500.0            # 1/s^2, PD stiffness on the gripper pitch
      kd_pitch: 100.0             # 1/s, PD damping on the gripper pitch rate
      brake_deceleration: 10.0    # m/s^2, safe state: horizontal braking of the pivot
      max_normal_force: 100.0     # N per jaw, gripper limit (commands are clipped to it)
      # The gripper as an actuator (swingup_sim.gripper; beyond the paper, whose gripper
      # changes its force at once). Figures of a Robotiq 2F-85 (2F-85 & 2F-140 Instruction
      # Manual, section 4 "Control" and section 6.1 "Specifications",
      # https://assets.robotiq.com/website-assets/support_documents/document/online/2F-85_2F-140_TM_InstructionManual_HTML5_20190503.zip/2F-85_2F-140_TM_InstructionManual_HTML5/Content/4.%20Control.htm):
      # force set through one byte of its Modbus RTU registers (0x00..0xFF, min..max force),
      # grip force 20-235 N, closing speed 20-150 mm/s. Derived here, not published:
      # - delay: one Modbus RTU write of the force register and one status read at 115200
      #   baud are ~15 + ~10 bytes of 11 bits each (~2.4 ms), plus the gripper's own cycle:
      #   4 ms (the issue's floor is 2 ms);
      # - tau: the force loop limits the motor current, which sets the force once the pads
      #   have deformed; with rubber pads of ~30 N/mm on the bar at the top closing speed,
      #   150 mm/s, the force rises at 4.5 kN/s, i.e. the 100 N clamp in ~22 ms; a first-order
      #   lag that reaches 90 % of a 100 N step in that time has tau = 22 / 2.3 ~ 10 ms (the
      #   issue's floor);
      # - rate limit: the same 150 mm/s x 30 N/mm = 4500 N/s;
      # - min force 0: the regrasp loosens the jaws below the datasheet's 20 N regulated
      #   minimum (the swing needs a few N); a gripper that cannot would not regrasp at all.
      gripper: lag                # lag (the actuator above) | ideal (the paper's instant force)
      gripper_tau_s: 0.01         # s, first-order time constant of the force response
      gripper_delay_s: 0.004      # s, transport delay of the command (whole physics substeps)
      gripper_rate_limit: 4500.0  # N/s, largest |rate of change| of the per-jaw force (0 = none)
      gripper_min_force: 0.0      # N per jaw, smallest force applied (commands are clipped)
      singularity_margin: 0.02    # m, closest approach of the wrist to a singular reach
      limits: urdf                # urdf: the UR5's URDF limits (torques saturate, a joint past its
                                  # velocity limit -> protective stop); none: the paper's ideal arm
      torque_limit_scale: 1.0     # 1, limits urdf: torques clipped to this x the URDF effort limit
                                  # (0 = no torque limit); ignored with limits none
    lockstep: true                # step only on the command answering the last state
    real_time_factor: 1.0         # free-running mode (lockstep false): sim s per wall s
    command_timeout: 0.5          # s (wall), no valid command while moving -> safe stop
    republish_period: 0.1         # s (wall), re-publish the waiting state this often
    marker_decimation: 33         # publish /swingup/markers every this many steps (30 Hz)
    initial_theta: 1.3962634015954636         # rad (80 deg), first episode's bar angle
    initial_pitch: 2.2689280275926285         # rad (130 deg), first episode's gripper pitch
    initial_theta_goal: -1.9198621771937625   # rad (-110 deg), first episode's goal (paper V)
