# The bar identified on the robot before the regrasp (issue 13: controller.identify, the
# probe of config/identification.yaml), each value with its 1-sigma. In the regrasp
# service response, the action results and scripts/demo --json ("identified").
bool valid                    # the probe ran and the regrasp planned with this bar
                              # (false: planned with bar.yaml; every number below NaN)
float64 mass                  # kg, m
float64 mass_sigma            # kg
float64 inertia               # kg m^2, I about the COM
float64 inertia_sigma         # kg m^2
float64 com_offset            # m, l: pivot to COM
float64 com_offset_sigma      # m
float64 nu                    # m (N m per N), kinetic torsional coefficient
float64 nu_sigma              # m
float64 probe_time_s          # s of sim time the probe took
float64 probe_travel_m        # m, the pivot's largest excursion during the probe
float64 theta_after_probe     # rad, measured bar angle the probe left the bar at: the regrasp's start
