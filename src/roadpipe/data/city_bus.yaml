# A 12 m two-axle city bus as an 8-DOF pitch-plane model, SI units: the second worked example
# of a vehicle file an owner fills in (config/survey_bus.yaml). Only what the pitch-plane model
# needs is given; the seat, the driver and the quarter car take the stated defaults
# (`roadpipe vehicle --check city_bus` lists them).
#
# Not a manufacturer's data sheet: representative values, derived as follows, for an
# unladen low-floor bus of 11.5 t with a rear engine (the c.o.g. nearer the rear axle):
# * unsprung masses: a front beam axle with wheels 700 kg, a driven rear axle with twin
#   wheels 1 200 kg; the body 9 600 kg;
# * pitch inertia: radius of gyration 3.0 m (a quarter of the 12 m length), 9 600 x 3.0^2;
#   dynamic index I / (M a_f a_r) = 1.07;
# * air suspension tuned to 1.2 Hz on each axle's static share of the body (front
#   9 600 x 2.2 / 5.9 = 3 580 kg, rear 6 020 kg): k = (2 pi 1.2)^2 x share; dampers at 25 % of
#   critical on that share, c = 0.5 sqrt(k x share);
# * tyres 900 kN/m each (275/70 R22.5): two at the front, four (twins) at the rear;
# * the accelerometer on the body 1.5 m ahead of the c.o.g. (on the floor behind the front
#   axle); the axle accelerometers on the axles.
# * the engine 2.9 m behind the c.o.g. (0.7 m behind the rear axle; only the optional
#   extraneous engine force acts there).
# Resulting modes (`roadpipe vehicle --check city_bus`, empty): pitch 1.09 Hz, bounce 1.15 Hz,
# axle hop 8.4 Hz front, 9.0 Hz rear; at 0.4 of the unladen mass in passengers 0.90 / 0.94 Hz.
name: city_bus_lpp_8dof
body:
  sprung_mass_kg: 9600.0
  pitch_inertia_kgm2: 86400.0         # 9 600 x 3.0^2
front_axle:
  unsprung_mass_kg: 700.0
  suspension_stiffness_npm: 2.035e+5  # (2 pi 1.2)^2 x 3 580
  suspension_damping_nspm: 1.35e+4    # 0.5 sqrt(k x 3 580)
  tyre_stiffness_npm: 1.8e+6          # 2 x 900 kN/m
rear_axle:
  unsprung_mass_kg: 1200.0
  suspension_stiffness_npm: 3.42e+5   # (2 pi 1.2)^2 x 6 020
  suspension_damping_nspm: 2.27e+4    # 0.5 sqrt(k x 6 020)
  tyre_stiffness_npm: 3.6e+6          # 4 x 900 kN/m (twin tyres)
geometry:                 # distances from the c.o.g., positive towards the front
  front_axle_m: 3.7
  rear_axle_m: 2.2
  engine_m: -2.9          # a rear engine
sensors:                  # where each body accelerometer is [m from the c.o.g., + forward]
  accel_sprung_mps2: 1.5
