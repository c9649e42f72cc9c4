# Three-tube concentric tube robot of the paper's Table I (Khadem et al. hardware).
# SI units: metres, 1/metres, pascals. Tubes are listed innermost first (tube 1).
name: table1
tubes:
  - name: tube_1
    precurvature: 21.3          # 1/m, constant over the curved section
    inner_diameter: 0.7e-3      # m
    outer_diameter: 1.1e-3      # m
    straight_length: 0.431      # m
    curved_length: 0.103        # m, at the distal end
    youngs_modulus: 6.4e+9      # Pa
    shear_modulus: 2.5e+9       # Pa
  - name: tube_2
    precurvature: 13.1
    inner_diameter: 1.4e-3
    outer_diameter: 1.8e-3
    straight_length: 0.332
    curved_length: 0.113
    youngs_modulus: 5.3e+9
    shear_modulus: 2.2e+9
  - name: tube_3
    precurvature: 0.1
    inner_diameter: 2.0e-3
    outer_diameter: 2.2e-3
    straight_length: 0.010
    curved_length: 0.005
    youngs_modulus: 4.7e+9
    shear_modulus: 3.0e+9
