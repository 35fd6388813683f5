# Three-tube CTR: the Table 2.4 tubes inside a straight stiff outer nitinol tube. SI units.
name: three-tube CTR (Table 2.4 tubes in a straight sheath)
tubes:
  - name: inner (Table 2.4)
    length: 0.080
    straight_length: 0.053      # precurved: the distal 27 mm
    youngs_modulus: 71.0e9
    outer_diameter: 0.406e-3
    inner_diameter: 0.203e-3
    radius_of_curvature: 0.027
    poissons_ratio: 0.33
  - name: middle (Table 2.4 outer)
    length: 0.060
    straight_length: 0.0335     # precurved: the distal 26.5 mm
    youngs_modulus: 71.0e9
    outer_diameter: 0.635e-3
    inner_diameter: 0.432e-3
    radius_of_curvature: 0.080
    poissons_ratio: 0.33
  - name: sheath (straight)
    length: 0.040
    youngs_modulus: 71.0e9
    outer_diameter: 0.900e-3
    inner_diameter: 0.700e-3
    radius_of_curvature: null
    poissons_ratio: 0.33
