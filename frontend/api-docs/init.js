// The API docs page (/docs): Swagger UI from the swagger-ui-dist package, served by the
// study server under its own Content-Security-Policy (no inline script, nothing from
// elsewhere). When the server keeps its schema behind the researcher token, the token the
// dashboard keeps for this tab is used, or asked for here.
(function () {
  "use strict";
  var TOKEN_KEY = "preflab.admin_token";
  var root = document.getElementById("swagger-ui");
  var needsToken = document.body.getAttribute("data-schema") === "researcher";

  function storedToken() {
    try {
      return window.sessionStorage.getItem(TOKEN_KEY);
    } catch (e) {
      return null;
    }
  }

  function show(token) {
    var headers = token ? { Authorization: "Bearer " + token } : {};
    fetch("/openapi.json", { headers: headers })
      .then(function (response) {
        if (response.status === 401) {
          try {
            window.sessionStorage.removeItem(TOKEN_KEY);
          } catch (e) {
            /* storage unavailable */
          }
          ask("That researcher token is not valid.");
          return null;
        }
        if (!response.ok) throw new Error("HTTP " + response.status);
        return response.json();
      })
      .then(function (spec) {
        if (!spec) return;
        root.textContent = "";
        window.SwaggerUIBundle({
          spec: spec,
          domNode: root,
          requestInterceptor: function (request) {
            if (token && !request.headers.Authorization) {
              request.headers.Authorization = "Bearer " + token;
            }
            return request;
          },
        });
      })
      .catch(function (error) {
        root.textContent = "The API schema could not be loaded: " + error.message;
      });
  }

  function ask(problem) {
    root.textContent = "";
    var form = document.createElement("form");
    var label = document.createElement("label");
    label.textContent = "Researcher token ";
    var input = document.createElement("input");
    input.type = "password";
    input.autocomplete = "off";
    input.required = true;
    label.appendChild(input);
    var button = document.createElement("button");
    button.type = "submit";
    button.textContent = "Show the API";
    var note = document.createElement("p");
    note.textContent =
      (problem ? problem + " " : "") +
      "The API schema of this server is shown to researchers only.";
    form.appendChild(note);
    form.appendChild(label);
    form.appendChild(button);
    form.addEventListener("submit", function (event) {
      event.preventDefault();
      var token = input.value.trim();
      try {
        window.sessionStorage.setItem(TOKEN_KEY, token);
      } catch (e) {
        /* storage unavailable: the token lives in this page only */
      }
      show(token);
    });
    root.appendChild(form);
    input.focus();
  }

  var token = storedToken();
  if (needsToken && !token) ask("");
  else show(needsToken ? token : null);
})();
