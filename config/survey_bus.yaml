# roadpipe survey of a city bus: the second worked example of your own vehicle (the first is
# the passenger car of config/survey.yaml). An overlay: the workflow reads config/survey.yaml
# first and this file over it, so only what differs is here.
#   snakemake -j2 -s workflow/Snakefile.survey --keep-going all --configfile config/survey_bus.yaml
#
# The bus is src/roadpipe/data/city_bus.yaml (`roadpipe vehicle --check city_bus`): a vehicle
# file with only the pitch-plane model filled in, its body accelerometer 1.5 m ahead of the
# c.o.g. (declared there, `sensors:`), so the simulation of its training drives, its
# calibration and its range model all see the sensor where it is. The example's logger files
# come from another bus: the data sheet x U(0.9, 1.1) per mass, stiffness and damping
# (example.true_vehicle), its c.o.g. 0.1 m further forward, the sensor where it is, carrying 0-40 % of its unladen mass
# in passengers, at 10-50 km/h with slow-downs to a crawl at stops.
# Measured: see config/README.md, "The city bus".
results_dir: results/survey_bus

vehicle: city_bus

# The bus's own operating range, not the car's: its range model is trained on 8-60 km/h
# (a stretch outside that, a stop, is masked and its drive marked partial in drives.csv).
training:
  speed_range_kmh: [8.0, 60.0]
  sinusoid_kmh: [8.0, 60.0]  # the speed profiles' own speeds follow the range too
  cruise_kmh: [15.0, 60.0]
drive_conditions:
  min_speed_kmh: 3.0         # a slow-down (stop_and_go) crawls at 3 km/h: below the range, masked
  payload_range: [0.0, 0.4]  # passengers: 0-40 % of the unladen gross mass (0-4.6 t)

range_linear:
  # a cubic in ln(speed), s = 0 at 22 km/h and 1 at 60 (config/README.md, "The city bus")
  speed_basis: {centre_kmh: 22.0, scale_kmh: 38.0, degree: 3, variable: log_speed}

# The calibration run: the empty bus (driver only) at 30 km/h over the 2 km known stretch.
calibration:
  speed_kmh: 30.0

example:
  true_vehicle: {uncertainty: 0.10, seed: 9700, cog_shift_m: 0.1}   # its c.o.g. 0.1 m ahead of the sheet's
  seed: 9750
  speed_range_kmh: [10.0, 50.0]
  sinusoid_kmh: [10.0, 50.0]
  cruise_kmh: [20.0, 50.0]   # stop_and_go: cruise 20-50 km/h, slowing to 3 km/h at a stop
  min_speed_kmh: 3.0
