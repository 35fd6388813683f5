# Ch. 2.4.3: the Table 2.4 inner tube with radius of curvature linear in s, 27 mm at the base
# and 9 mm at the tip.
name: Variable-curvature tube (Ch. 2.4.3)
length: 0.027
youngs_modulus: 71.0e9
outer_diameter: 0.406e-3
inner_diameter: 0.203e-3
radius_of_curvature: {base: 0.027, tip: 0.009}
