# Outer tube of the eye-surgery CTR, Table 2.4 (nitinol, E = 71 GPa). SI units.
name: CTR outer tube (Table 2.4)
length: 0.0265
youngs_modulus: 71.0e9
outer_diameter: 0.635e-3
inner_diameter: 0.432e-3
radius_of_curvature: 0.080
