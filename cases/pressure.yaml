# Pressure-controlled injection into the paper's cell: the pressure at the
# port, p(a) - p(b), is held instead of the rate, and the rate follows.
# The paper fits only the product K k; holding a pressure needs K itself.
# K = 2 kPa is an assumed value (the hydrogel beads' Young modulus is about
# 20 kPa, Sec. II); with k = K k / K the poroelastic time and beta are the
# paper's. 14 Pa is about the steady pressure at 16 mL/min (14.1 Pa).
# Run it:  porolines run cases/pressure.yaml
cell:
  outer_radius: 105.25 mm   # b (Appendix A)
  gap: 1.44 mm              # h (Appendix A)
  port_radius: 1.25 mm      # a0 (Fig. 1 caption)
fluid:
  viscosity: 0.012 Pa*s     # mu (Appendix A)
packing:
  porosity: 0.51            # phi_f0 (Sec. II)
  bulk_modulus: 2 kPa       # K: assumed, see above
  permeability: 4.431e-8 m^2  # k = K k / K, K k = 8.862e-5 Pa m^2 (cases/q16.yaml)
  etak: 6.646e-4 Pa*s*m^2   # beta = 5 (Sec. V)
law:
  name: kelvin-voigt
  parameters: {elastic: hertz}
schedule:
  phases:
    - {name: injection, pressure: 14 Pa, duration: 135 s}
    - {name: relaxation, rate: 0 mL/min, duration: 135 s}
numerics:
  output_interval: 1 s
