# Consolidation of the paper's beads in a column (planar cell): a rigid,
# impermeable piston at x = a loads the packing, whose fluid drains through
# a rigid permeable plug at x = b (Terzaghi's problem with drainage at one
# end); then the load is removed and the packing swells back.
# The beads and fluid are those of cases/q16.yaml: K = 2 kPa, so the load
# of 20 Pa is P/K = 0.01, and T_pe = mu b^2 / (K k) = 12.2 s for b = 10 cm.
# Run it:  porolines run cases/consolidation.yaml
cell:
  geometry: planar
  piston: impermeable
  outer_radius: 100 mm      # b: the plug's position
  port_radius: 5 mm         # a0: the piston's starting position
  area: 1 cm^2              # A: the column's cross-section
fluid:
  viscosity: 0.012 Pa*s
packing:
  porosity: 0.51
  bulk_modulus: 2 kPa
  permeability: 4.431e-8 m^2   # K k = 8.862e-5 Pa m^2, as in q16
  skeleton_viscosity: 1.354e4 Pa*s   # beta = eta k / (mu b^2) = 5
law:
  name: kelvin-voigt
  parameters: {elastic: hertz}
schedule:
  phases:
    - {name: loading, load: 20 Pa, duration: 300 s}
    - {name: unloading, load: 0 Pa, duration: 300 s}
numerics:
  output_interval: 1 s
