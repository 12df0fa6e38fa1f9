# Episodes start at the env's own spawn (the paper's protocol).
enabled: false
