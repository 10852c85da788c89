# Injection into the centre of a spherical packing of the paper's beads:
# the same model in three dimensions (cell.geometry: spherical), fluid
# leaving through a permeable rigid shell at r = b. The packing and the
# fluid are those of cases/q16.yaml; the rate gives alpha = mu Q / (4 pi b
# K k) = 0.012, a compaction of a few percent as in the paper's cell.
# Run it:  porolines run cases/sphere.yaml
cell:
  geometry: spherical
  outer_radius: 50 mm       # b, the rigid permeable shell
  port_radius: 2.5 mm       # a0, the injection needle's tip
fluid:
  viscosity: 0.012 Pa*s
packing:
  porosity: 0.51
  Kk: 8.862e-5 Pa*m^2
  etak: 1.5e-4 Pa*s*m^2     # beta = eta k / (mu b^2) = 5
law:
  name: kelvin-voigt
  parameters: {elastic: hertz}
schedule:
  phases:
    - {name: injection, rate: 3.3 L/min, duration: 60 s}
    - {name: relaxation, rate: 0 L/min, duration: 60 s}
numerics:
  output_interval: 0.5 s
