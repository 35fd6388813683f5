# Ch. 2.4.4: the catheter of Ch. 2.4.1 with EI(s) = EI (1 - s / 2S): EI at the base, EI/2 at the tip.
name: Catheter with linear stiffness (Ch. 2.4.4)
length: 0.050
flexural_rigidity: {base: 1.7185e-5, tip: 0.85925e-5}
radius_of_curvature: null
