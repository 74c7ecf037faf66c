"""The `twin` node: the physics paced against the clock, its devices, its parameters,
its messages, and the same run written as a bag (`flm simulate --bag`)."""
