"""MAVLink side of protean-mav: links and signing, the mission protocol and FTP (sans-IO
state machines and their drivers), upload and download, parameters, the time-keeper on a
link, and ``watch``."""
