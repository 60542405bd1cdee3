"""cosim: the Exudyn plant coupled to actuator FMUs through fmpy, and the energy accounting (uses multibody)."""
