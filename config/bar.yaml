# The pinched bar and its contact with the jaws (SI units): the paper's Section V values.
# Under the /** wildcard, so every node (simulator and controller) reads the same bar.* values.
# The one home of these values: BarParams() reads its defaults from this file (installed to
# share/swingup_core/config).
/**:
  ros__parameters:
    bar:
      mass: 0.171            # kg, m
      inertia_com: 7.7e-5    # kg m^2, I about the COM (in-plane rotation)
      com_offset: 0.08       # m, l: pivot to COM
      nu: 0.0015             # m (N m per N of normal force), kinetic torsional coefficient
      gamma: 0.0018          # m (N m per N), static torsional coefficient (not in the paper: 1.2 nu)
      mu: 0.8                # dimensionless, linear (tangential) friction coefficient
      gravity: 9.81          # m/s^2, g
