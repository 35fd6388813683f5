# Two-tube CTR from the Table 2.4 tubes (nitinol, E = 71 GPa), each given a straight proximal
# part so that both precurved parts can leave the base. SI units.
name: two-tube CTR (Table 2.4 tubes)
tubes:
  - name: inner (Table 2.4)
    length: 0.060
    straight_length: 0.033      # precurved: the distal 27 mm
    youngs_modulus: 71.0e9
    outer_diameter: 0.406e-3
    inner_diameter: 0.203e-3
    radius_of_curvature: 0.027
    poissons_ratio: 0.33
  - name: outer (Table 2.4)
    length: 0.040
    straight_length: 0.0135     # precurved: the distal 26.5 mm
    youngs_modulus: 71.0e9
    outer_diameter: 0.635e-3
    inner_diameter: 0.432e-3
    radius_of_curvature: 0.080
    poissons_ratio: 0.33
