"""Action Frame and egocentric frame construction (pure numpy) and the transformer node."""
