"""The scenarios shipped with railobs-sim (TOML files; this module only makes them package data)."""
