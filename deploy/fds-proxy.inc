# What every FDS Planner location needs (included by nginx.conf and nginx-tls.conf).
proxy_pass http://fds;
proxy_http_version 1.1;
proxy_set_header Upgrade $http_upgrade;
proxy_set_header Connection $connection_upgrade;
# The Host the browser sent, with its port: the server checks the page's Origin against it.
proxy_set_header Host $http_host;
proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
proxy_set_header X-Forwarded-Proto $scheme;
# A session is one websocket, open as long as the tab is.
proxy_read_timeout 1h;
proxy_send_timeout 1h;
add_header Set-Cookie "fds_replica=$fds_route; Path=/; HttpOnly; SameSite=Strict" always;
