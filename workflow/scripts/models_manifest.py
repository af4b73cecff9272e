"""Manifest of the trained models for `roadpipe reconstruct` (rule models_manifest)."""
from roadpipe.reconstruction import store
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    path = store.write_manifest(params.models_dir, params.assessment)
    print(f"wrote {path} for {len(inputs)} model files")


run(main, globals())
