# The inner tube of Table 2.4 alone (nitinol, E = 71 GPa), its 27 mm all precurved. SI units.
name: Table 2.4 inner tube alone
tubes:
  - name: inner (Table 2.4)
    length: 0.027
    youngs_modulus: 71.0e9
    outer_diameter: 0.406e-3
    inner_diameter: 0.203e-3
    radius_of_curvature: 0.027
    poissons_ratio: 0.33
