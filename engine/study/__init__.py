"""Design-of-experiments studies: schema, designs, runner, results store, distributed execution."""
