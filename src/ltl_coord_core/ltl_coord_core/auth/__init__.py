"""Message authentication of a closed team: the team key file, the HMAC tags of the messages that
change the team's behaviour, and the count of the messages refused."""
