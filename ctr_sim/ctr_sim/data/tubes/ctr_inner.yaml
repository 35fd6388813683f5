# Inner tube of the eye-surgery CTR, Table 2.4 (nitinol, E = 71 GPa). SI units.
name: CTR inner tube (Table 2.4)
length: 0.027              # m, total arc length S
youngs_modulus: 71.0e9     # Pa
outer_diameter: 0.406e-3   # m
inner_diameter: 0.203e-3   # m
radius_of_curvature: 0.027 # m, constant
