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
      # changes its force at once). Figures of a Robotiq 2F-85, checked (issue 13) against:
      # [M] 2F-85 & 2F-140 Instruction Manual (HTML5, 2019-05-03), section 4 "Control",
      # https://assets.robotiq.com/website-assets/support_documents/document/online/2F-85_2F-140_TM_InstructionManual_HTML5_20190503.zip/2F-85_2F-140_TM_InstructionManual_HTML5/Content/4.%20Control.htm
      # and its Modbus RTU examples; [C] Robotiq 2-Finger Adaptive Gripper Instruction
      # Manual (2016), 4.7.1 "Connection setup",
      # https://manualshive.com/ru/manual/robotiq/2-finger-140/2-finger-140_instruction-manual_1471358-55.html
      # Published there: the force is one byte of the output registers (0x00 minimum ..
      # 0xFF maximum force, [M] byte 5), and it "fixes the maximum current sent to the
      # motor while in motion" ([C] p. 42): a current limit, not a regulated force;
      # Modbus RTU on RS-485 at 115200 bps, 8 data bits, 1 stop bit, no parity; "200 Hz is
      # the usual speed when commanding / reading", commands at least 5 ms apart ([C]); a
      # "go to" write is a 15-byte frame, its reply 8 bytes ([M] examples). Not found in
      # what was searched, so approximate: the grip force range 20-235 N and closing speed
      # 20-150 mm/s usually quoted from Robotiq's spec sheet (the speed only on a third
      # party's page). Derived here, not published:
      # - delay: the 15-byte write at 10 bits a byte (8N1) takes 1.3 ms, and it waits for
      #   the gripper's 5 ms (200 Hz) cycle, 2.5 ms on average: 3.8 -> 4 ms (6.3 ms at
      #   worst; the studies' 5 ms covers most of it; the issue's floor is 2 ms). The 200 Hz
      #   sampling itself (a new setpoint at most every 5 ms) is not modelled;
      # - rate limit: the force builds as the fingers squeeze at the closing speed until
      #   the current limit; rubber pads of ~30 N/mm (assumed, not published) at 150 mm/s
      #   give 4500 N/s, the 100 N clamp in ~22 ms;
      # - tau: the first-order lag that reaches 90 % of a step in those ~22 ms,
      #   tau = 22 ms / ln(10) ~ 10 ms (the issue's floor);
      # - min force 0: the regrasp loosens the jaws below the 20 N regulated minimum (the
      #   swing needs a few N), which a 2F-85 cannot: the model takes its bus and its
      #   speed, not its control law. Its one-byte force setting (~0.8 N a count over
      #   20-235 N) is not modelled either.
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
    record_in_process: true       # the bag recorder (node bag_recorder) runs in this
                                  # process, the 1 kHz topics reach its writer without a
                                  # DDS reader (false: none, or a separate bag_recorder)
    initial_theta: 1.3962634015954636         # rad (80 deg), first episode's bar angle
    initial_pitch: 2.2689280275926285         # rad (130 deg), first episode's gripper pitch
    initial_theta_goal: -1.9198621771937625   # rad (-110 deg), first episode's goal (paper V)
