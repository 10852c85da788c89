# A pressuremeter test in the paper's cell (cylindrical, the Hele-Shaw cell
# of cases/q16.yaml): a rigid impermeable cylinder of radius a0 at the
# centre expands at a held speed (displacement control), pushing the beads
# outward while the fluid drains at the rim; then it stops, held in place,
# and the load on it relaxes as the packing consolidates.
# K = 2 kPa and k = 4.43e-8 m^2 give K k = 8.862e-5 Pa m^2, as in q16.
# Run it:  porolines run cases/pressuremeter.yaml
cell:
  geometry: cylindrical
  piston: impermeable
  outer_radius: 105.25 mm
  port_radius: 5 mm         # a0: the probe's radius at rest
  gap: 1.44 mm
fluid:
  viscosity: 0.012 Pa*s
packing:
  porosity: 0.51
  bulk_modulus: 2 kPa
  permeability: 4.431e-8 m^2
  skeleton_viscosity: 1.354e4 Pa*s   # beta = eta k / (mu b^2) = 4.5
law:
  name: kelvin-voigt
  parameters: {elastic: hertz}
schedule:
  phases:
    - {name: expansion, wall_velocity: 0.5 mm/s, duration: 6 s}
    - {name: hold, wall_velocity: 0 mm/s, duration: 300 s}
numerics:
  output_interval: 1 s
