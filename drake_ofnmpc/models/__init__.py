"""Models of the class: the model interface (SystemModel), the code generator, the flexible-joint manipulator, the two-link arm, their MultibodyPlants."""
