"""Hyperelastic material fitting and validity checks (FEBio conventions).

>>> from febkit.fit import fit, check_validity, get_preset
>>> res = fit("ogden 3", lam, sigma)                 # robust, validity-constrained
>>> print(res.summary()); xml = res.material_xml(k=1000)
>>> check_validity("ogden 3", get_preset("thesis-steady-state").param_vector, (0.6, 1.15))
"""
import importlib

#: public name -> the submodule defining it. Imported on first use (PEP 562), so that
#: ``febkit solve``, whose command line lists ``febkit fit`` among its sub-commands, does not
#: load scipy.optimize and scipy.stats (0.5–0.8 s of a 2.5–3.0 s small solve from the
#: command line)
_SOURCES = {
    "febio_xml": ("febio_parameters", "material_xml"),
    "fitting": ("FitError", "FitResult", "StartRecord", "default_valid_range", "fit", "solve_lsi"),
    "models": ("MEASURES", "MODES", "Model", "energy", "get_model", "mode_log_stretches",
               "principal_stress_differences", "stress", "stress_slope"),
    "presets": ("PRESETS", "THESIS_TABLE_2_1", "Preset", "get_preset", "list_presets"),
    "validity": ("DEFAULT_RANGE", "Check", "ValidityReport", "check_validity", "is_valid"),
}
_WHERE = {name: mod for mod, names in _SOURCES.items() for name in names}

__all__ = [
    "fit", "FitResult", "FitError", "StartRecord", "default_valid_range", "solve_lsi",
    "Model", "get_model", "stress", "stress_slope", "energy", "principal_stress_differences",
    "mode_log_stretches", "MODES", "MEASURES",
    "check_validity", "is_valid", "ValidityReport", "Check", "DEFAULT_RANGE",
    "material_xml", "febio_parameters",
    "Preset", "PRESETS", "THESIS_TABLE_2_1", "get_preset", "list_presets",
]


def __getattr__(name):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
