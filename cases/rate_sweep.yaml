# Fig. 2c of MacMinn, Dufresne & Wettlaufer, PRX 5, 011020 (2015), one run
# per rate: the cavity area against the injection rate, with one K k for all
# rates (App. B). A single rate is held until the cavity is steady; sweep it:
#   porolines sweep cases/rate_sweep.yaml --vary "schedule.phases.0.rate=4 mL/min,8 mL/min,12 mL/min,16 mL/min,20 mL/min,24 mL/min,28 mL/min"
# writes study/sweep.csv (each run's largest area beside the semi-analytic
# steady area, units in the headers) and study/sweep.png.
# (porolines steady cases/rates.yaml gives the steady areas alone, at once.)
cell: {outer_radius: 105.25 mm, gap: 1.44 mm, port_radius: 1.25 mm}
fluid: {viscosity: 0.012 Pa*s}
packing:
  porosity: 0.51
  Kk: 8.862e-5 Pa*m^2       # T_pe = 1.5 s, as for cases/q16.yaml
  etak: 6.646e-4 Pa*s*m^2   # beta = 5
schedule:
  phases:
    - {name: injection, rate: 16 mL/min, until: [steady]}
events:
  steady_tolerance: 1.0e-6  # |da/dt| in units of b / T_pe
numerics: {output_interval: 2 s}
