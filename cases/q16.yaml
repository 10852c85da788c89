# Fig. 2a of MacMinn, Dufresne & Wettlaufer, PRX 5, 011020 (2015):
# injection at 16 mL/min for about 135 s, then relaxation; three cycles.
# Run it:  porolines run cases/q16.yaml
cell:
  outer_radius: 105.25 mm   # b: working-area diameter 210.5 mm (Appendix A)
  gap: 1.44 mm              # h (Appendix A)
  port_radius: 1.25 mm      # a0: port diameter about 2.5 mm (Fig. 1 caption)
fluid:
  viscosity: 0.012 Pa*s     # mu: 61 % glycerol in water at 20 C (Appendix A)
packing:
  porosity: 0.51            # phi_f0: packings 0.506 to 0.515 (Sec. II, Fig. 2c)
  # The paper fits K k to the steady cavity and eta k to the rate (App. B):
  # T_pe = mu b^2 / (K k) = 1.5 s and beta = eta k / (mu b^2) = 5 (Sec. V).
  Kk: 8.862e-5 Pa*m^2       # = 0.012 Pa s * (0.10525 m)^2 / 1.5 s
  etak: 6.646e-4 Pa*s*m^2   # = 5 * 0.012 Pa s * (0.10525 m)^2
law:
  name: kelvin-voigt        # sigma = f(phi) + beta Dphi/Dt (eq. B7)
  parameters: {elastic: hertz}
schedule:
  cycles: 3
  phases:
    - {name: injection, rate: 16 mL/min, duration: 135 s}   # Fig. 2a caption
    - {name: relaxation, rate: 0 mL/min, duration: 135 s}   # the paper shows about as long
numerics:
  cells: 400
  stretching: 1.5
  rtol: 1.0e-6
  output_interval: 1 s
