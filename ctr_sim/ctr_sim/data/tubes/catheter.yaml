# Ch. 2.4.1: straight catheter, S = 50 mm, E = 350 MPa, I = 4.91e-2 mm^4, so
# EI = 350e6 * 4.91e-14 = 1.7185e-5 N m^2.
name: Straight catheter (Ch. 2.4.1)
length: 0.050
flexural_rigidity: 1.7185e-5
radius_of_curvature: null
