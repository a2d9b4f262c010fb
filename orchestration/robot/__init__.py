"""The robot server (`activepusher robot serve`): the labeller protocol's robot side, with the
executor that pushes (the user's class, or the simulator), the label store and the HTTP app."""
