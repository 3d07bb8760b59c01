# The probe that identifies the bar on the robot before the regrasp
# (swingup_controller.identification.ProbeConfig), SI units and radians. The one home of
# these values: ProbeConfig() reads its defaults from this file (installed to
# share/swingup_controller/config). Floats keep a decimal point: ROS refuses an integer
# literal for a double parameter.
/**:
  ros__parameters:
    identification:
      # (a) Bar clamped: the pivot runs x0 -> x0 + travel -> x0 along its line,
      # x = travel/2 (1 - cos(2 pi t / period)), cycles times; the arm's joint efforts give
      # m and m l (the bar's wrench is linear in its inertial parameters).
      travel: 0.04                # m, pivot travel of the clamped excitation (peak to peak)
      period_s: 0.5               # s, one excitation cycle (peak |a| = travel/2 (2 pi/period)^2)
      cycles: 2                   # 1, excitation cycles
      settle_s: 0.1               # s, at rest after the excitation and after the swing
      clamp_force: 100.0          # N per jaw, the clamp during the excitation and after the swing
      # (b) Loosened grip, pivot still: the bar swings from its angle under gravity and the
      # jaws' Coulomb torque 2 nu f_N; theta gives (I + m l^2) / (m l) and nu / (m l).
      # The grip ramps down from clamp_force until the bar breaks away (whatever its true
      # nu and gamma), never below slip_margin x eq. (11) at the bar's rate force_lead_s
      # ahead (bar.yaml's bar), which then follows the swing.
      slip_margin: 1.0            # 1, x eq. (11)'s f_N (bar.yaml's bar; eq. 11 sizes with mu
                                  # for two jaws: 2x the physical bound)
      release_tau_s: 0.01         # s, e-folding time of the ramp down from clamp_force
      force_lead_s: 0.05          # s, look-ahead of the bound on the bar's rate (> the 20 ms
                                  # / 5 ms gripper's lag + delay)
      half_swings: 4              # 1, even: the bar is clamped back on its starting side
      stuck_s: 0.03               # s, the swing also ends once the bar has been still this long
      stuck_rate: 0.15            # rad/s, |moving average of theta_dot| of a still bar
      swing_timeout_s: 3.0        # s, longest loosened swing before the probe gives up
      min_amplitude: 0.1          # rad, least bar angle from hanging that swings without a kick
      kick_acceleration: 5.0      # m/s^2, the pivot pulse that starts a swing the loosened grip
                                  # alone would not (near hanging, or held near upright)
      kick_s: 0.075               # s, each of the kick's 2 pulses (+, -: at rest, 2.8 cm on)
      rate_window: 21             # 1, samples of the centred moving average of theta_dot that
                                  # finds the turning points
      windows_per_half_swing: 2   # 1, modulating-function windows per half-swing
      # The controller's PROBE phase holds the bar clamped at rest this long after the probe
      # while the fit (~1-4 s of wall time) runs on its worker thread: a fixed number of
      # steps, so that a regrasp's course does not depend on the fit's wall time (it holds on
      # past this, only then, if the fit is slower than the held steps)
      fit_hold_s: 2.0             # s (sim)
