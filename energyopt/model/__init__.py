"""Model objects from data files: drive-train parameters, the machine's multibody model, losses, DC links, study files."""
