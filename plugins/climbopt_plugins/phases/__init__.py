"""Built-in climbopt plugins, registered through the `climbopt` entry-point group."""
