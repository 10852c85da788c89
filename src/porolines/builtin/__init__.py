"""The constitutive laws shipped with porolines, registered as plugins."""
