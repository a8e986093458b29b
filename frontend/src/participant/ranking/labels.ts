/** The names the ranking screen gives its boxes and its Favorite drop zone. */

export const FAVORITE_ZONE = "favorite";

export function candidateLabel(index: number): string {
  return `Candidate ${String.fromCharCode(65 + index)}`;
}
