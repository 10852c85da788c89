# Relaxation under a lower unloading viscosity. The paper's model "relaxes
# much more slowly than the experiment", since dissipation likely differs
# between loading and unloading (Sec. V). The hysteretic law keeps the
# paper's eta k in compaction and uses unloading * eta k in dilation.
# Compare: porolines run cases/relaxation_unloading_{1.0,0.5,0.2}.yaml
cell: {outer_radius: 105.25 mm, gap: 1.44 mm, port_radius: 1.25 mm}
fluid: {viscosity: 0.012 Pa*s}
packing: {porosity: 0.51, Kk: 8.862e-5 Pa*m^2, etak: 6.646e-4 Pa*s*m^2}
law:
  name: hysteretic
  parameters: {elastic: hertz, unloading: 1.0}   # 1.0 is Kelvin-Voigt
schedule:
  phases:
    - {name: injection, rate: 16 mL/min, duration: 135 s}
    - {name: relaxation, rate: 0 mL/min, duration: 270 s}
