"""Every localized-roughness exceedance of the ok drives: localized.csv + localized.json
(rule survey_localized)."""
from roadpipe.applications import survey
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    s = survey.localized_table(list(inputs), outputs.csv, outputs.summary, dict(params.localized))
    print(f"{s['exceedances']} exceedances of {s['threshold_m_per_km']:g} m/km (continuous IRI "
          f"over {s['base_m']:g} m) on {s['drives_with_exceedances']} of {s['drives_ok']} drives, "
          f"{s['length_m']:.1f} m of {s['km_reconstructed']:.2f} km")


run(main, globals())
