# Injection into the end of a column of the paper's beads (planar cell,
# cell.geometry: planar): fluid enters at x = a (the inlet, port_radius
# from the closed end) and leaves through a rigid permeable plug at x = b.
# The packing and fluid are those of cases/q16.yaml; alpha = mu Q b / (A K k)
# = 0.004 and beta = 5, as in the paper's cell.
# Run it:  porolines run cases/planar.yaml
cell:
  geometry: planar
  outer_radius: 100 mm      # b: the plug's position
  port_radius: 5 mm         # a0: the inlet's position
  area: 1 cm^2              # A: the column's cross-section
fluid:
  viscosity: 0.012 Pa*s
packing:
  porosity: 0.51
  Kk: 8.862e-5 Pa*m^2
  etak: 6.0e-4 Pa*s*m^2     # beta = eta k / (mu b^2) = 5
law:
  name: kelvin-voigt
  parameters: {elastic: hertz}
schedule:
  phases:
    - {name: injection, rate: 1.77 mL/min, duration: 300 s}
    - {name: relaxation, rate: 0 mL/min, duration: 300 s}
numerics:
  output_interval: 1 s
