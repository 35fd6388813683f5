name: fuzz-2000083
description: ctr fuzz case
duration: 0.20857004609574592
prb:
  dof: 15
estimator:
  method: model
  eta: 0.9160585373763498
  point_contact: false
  bandwidth: null
  wall_drift: 0.0
  mismatch_window: 0.6608324703227052
environment:
  wall_gap: 6.30990760369821e-06
  ke: 163338.04705100396
  friction: 0.1508076910281727
  normal_angle: -0.11485790428841239
  motion:
    amplitude: 0.0
    frequency: 0.0
controller:
  working_mode: case1
  architecture: hybrid
  rate: 774.4729245576139
  contact_threshold: 0.0004387025804882806
  approach_speed: 7.406492922055941e-05
  ke_guess: null
  touchdown_confidence: 2.1933017185830295
  ceiling_confidence: 0.045027084052622346
  force_sigma_limit: 0.0014930933862261865
gains:
  force:
    kp: 79.41947877384743
    ki: 3065.829365708161
  position:
    kp: 214.30667624713428
    ki: 22772.233499538776
  normal_kp: 18.784432938035863
reference:
  force:
    type: cosine
    start: 0.0004997026993842249
    amplitude: 0.0003343147738165982
    period: 4.787663103340252
  position:
    type: ramp
    start: -1.0084038471905126e-07
    final: 0.00014615174342368144
    duration: 0.3856680505830057
safety:
  force_ceiling: 0.005518369912269575
  tip_speed: 0.00011323276760368755
  above_retinal_limit: false
joints:
  initial:
  - 0.015428217570311232
  - -0.17654633536195474
  - 0.02571348067855465
  limits:
  - - 0.007969110637663602
    - 0.019316304098404662
  - - -0.5034988927921936
    - -0.0005978073373915094
  - - 0.025051114123516557
    - 0.029298030485399723
  servo_time_constant: 0.002099187641085331
tracker:
  latency: 0.0012912007228286376
  seed: 77707966
  noise: 0.0
  angle_noise: 0.0
evaluation:
  settle_time: 0.08688540566056235
tube:
  name: fuzz tube
  length: 0.04599238374923126
  youngs_modulus: 65128016615.66504
  outer_diameter: 0.0006256888759983183
  inner_diameter: 0.0003960421462943223
  radius_of_curvature:
    base: 0.1917202223391108
    tip: 0.15007335410411957
