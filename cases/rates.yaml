# Fig. 2c of the paper: the steady cavity area against the injection rate,
# with one K k for all rates (App. B). The paper does not list its rates;
# these span its range (16 mL/min in Fig. 2a, 24 mL/min in Fig. 1b).
# Each rate is held until the cavity is steady, then the next one starts.
#   porolines steady cases/rates.yaml     (semi-analytic, instant)
#   porolines run cases/rates.yaml        (transient staircase, then a rates plot)
# Not for sweeps: --vary schedule.phases.0.rate on this case changes the first
# step only, and every run still climbs the whole staircase. For one run per
# rate, sweep cases/rate_sweep.yaml.
cell: {outer_radius: 105.25 mm, gap: 1.44 mm, port_radius: 1.25 mm}
fluid: {viscosity: 0.012 Pa*s}
packing:
  porosity: 0.51
  Kk: 8.862e-5 Pa*m^2       # T_pe = 1.5 s, as for cases/q16.yaml
  etak: 6.646e-4 Pa*s*m^2   # beta = 5
schedule:
  phases:
    - {rate: 4 mL/min, until: [steady]}
    - {rate: 8 mL/min, until: [steady]}
    - {rate: 12 mL/min, until: [steady]}
    - {rate: 16 mL/min, until: [steady]}
    - {rate: 20 mL/min, until: [steady]}
    - {rate: 24 mL/min, until: [steady]}
    - {rate: 28 mL/min, until: [steady]}
events:
  steady_tolerance: 1.0e-6  # |da/dt| in units of b / T_pe
numerics: {output_interval: 2 s}
