"""The study's side of a participant in a browser (participants.web): the seat's view rendered
large for a person, the page's texts and the web participant of a protocol's `kind = "web"` entry."""
