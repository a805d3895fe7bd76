"""The FMI layer: one thin pythonfmu class per FMU over the plain models, and their interface
tables. Only this sub-package imports pythonfmu (which every FMU carries in its resources/)."""
