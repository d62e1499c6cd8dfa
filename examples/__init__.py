"""The example scenario files (docs/scenarios.md), shipped with the package as data so
that an installed `prehension demo` runs one; `prehension scenario run examples/X.toml`
runs them from a checkout."""
