# roadpipe: the paper's experiment (Ngwangwa et al. 2010) end to end.
# `snakemake -j2 all` rebuilds every figure and table from config/config.yaml.
from pathlib import Path

from snakemake.utils import min_version

from roadpipe.applications.specs import validate_config

min_version("9.0")


configfile: "config/config.yaml"


# the schema's check as one line (unknown key: its path and the nearest known one); a user
# config's `key: null` removes that default (roadpipe.applications.specs.validate_config)
validate_config(config, Path(workflow.basedir, "workflow", "schemas", "config.schema.yaml"))


include: "workflow/rules/common.smk"
include: "workflow/rules/roads.smk"
include: "workflow/rules/vehicle.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/range.smk"
include: "workflow/rules/reconstruct.smk"
include: "workflow/rules/assess.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/realism.smk"


rule all:
    default_target: True
    input:
        all_outputs(),
