# roadpipe survey of the paper's haul truck: the third worked example of your own vehicle (the
# car is config/survey.yaml, the bus config/survey_bus.yaml). An overlay: the workflow reads
# config/survey.yaml first and this file over it, so only what differs is here.
#   snakemake -j2 -s workflow/Snakefile.survey --keep-going all --configfile config/survey_truck.yaml
#
# The truck is src/roadpipe/data/haul_truck.yaml (Ngwangwa et al. 2010). Its models
# (results/survey_truck/models) serve the fleet example's two truck vehicle ids,
# truck_loaded and truck_empty (roadpipe.fleet.fleet_example): one physical truck driven
# empty or with its rated payload, so the range model is trained over payloads 0-1.0 of the
# unladen gross mass (83 t: a haul truck carries about its own mass) and estimates the
# payload from each record (range_linear.payload_basis). The example's logger files come from
# another truck: the data sheet x U(0.9, 1.1) per mass, stiffness and damping, its c.o.g.
# 0.1 m ahead of the sheet's, at 20-60 km/h (a haul road's speeds).
results_dir: results/survey_truck

vehicle: haul_truck

# The truck's operating range: trained on 15-65 km/h, beyond the fleet's 20-60 on both sides.
# Its wheel hop is at ~4 Hz: at 15 km/h that is 0.96 cycles/m, inside the 2 cycles/m Nyquist
# of the 0.25 m grid.
training:
  speed_range_kmh: [15.0, 65.0]
  sinusoid_kmh: [15.0, 65.0]
  cruise_kmh: [20.0, 60.0]
drive_conditions:
  min_speed_kmh: 15.0        # stop_and_go slows to the range's lower end, no lower
  payload_range: [0.0, 1.0]  # empty to rated payload: 0-1.0 of the unladen gross mass (0-83 t)

range_linear:
  # a cubic in ln(speed), s = 0 at 30 km/h and 1 at 60
  speed_basis: {centre_kmh: 30.0, scale_kmh: 30.0, degree: 3, variable: log_speed}

# The calibration run: the empty truck at 40 km/h over the 2 km known stretch. The c.o.g.'s
# position is identifiable on the truck (config/README.md, "The c.o.g.'s position"): fitted.
calibration:
  speed_kmh: 40.0
  estimate_cog: true

example:
  true_vehicle: {uncertainty: 0.10, seed: 9800, cog_shift_m: 0.1}
  seed: 9850
  speed_range_kmh: [20.0, 60.0]
  sinusoid_kmh: [20.0, 60.0]
  cruise_kmh: [25.0, 60.0]
  min_speed_kmh: 20.0
